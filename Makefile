# The two commands of the README: `make demo` and `make test`. Both install what they need first.
VENV := .venv
ROVI := $(VENV)/bin/rovi
PYTEST := $(VENV)/bin/pytest

.PHONY: deps demo test firmware sim generate install clean

deps:
	./tools/install-deps.sh

# The closed-loop demo: the unchanged daemon in the simulated world (emulated firmware), then its
# metrics and the path of the top-down picture of what happened.
demo: deps
	mkdir -p build
	$(ROVI) world run demo --plot build/demo.png

generate: deps
	$(VENV)/bin/python protocol/generate.py

test: deps
	$(MAKE) -C firmware all
	$(MAKE) -C firmware/sim
	$(PYTEST) -q --durations=30

# rovi in its own venv (/opt/rovi), linked to the unit's ExecStart path; a config already there is kept.
install: deps
	[ -x /opt/rovi/bin/python ] || python3 -m venv /opt/rovi
	/opt/rovi/bin/python -m pip install -q .
	ln -sf /opt/rovi/bin/rovi /usr/local/bin/rovi
	getent group i2c >/dev/null || groupadd --system i2c
	install -D -m 0644 systemd/rovi.service /etc/systemd/system/rovi.service
	install -D -m 0644 systemd/99-rovi.rules /etc/udev/rules.d/99-rovi.rules
	[ -f /etc/rovi/rovi.yaml ] || install -D -m 0644 examples/turbopi.yaml /etc/rovi/rovi.yaml
	/usr/local/bin/rovi check -c /etc/rovi/rovi.yaml
	-udevadm control --reload-rules && udevadm trigger --subsystem-match=tty
	-systemctl daemon-reload

clean:
	rm -rf $(VENV) build *.egg-info
	-$(MAKE) -C firmware clean
	-$(MAKE) -C firmware/sim clean
