# An empty floor with nothing on it: for experiments on the robot itself (rovi world tune).
description: an empty 6 m x 6 m floor
floor: {size: [6.0, 6.0], origin: [-3.0, -3.0], color: grey}
