import sys

from auvftc.cli import main

sys.exit(main())
