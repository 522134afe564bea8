import sys

from rovi.cli import main

sys.exit(main())
