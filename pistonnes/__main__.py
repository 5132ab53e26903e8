import sys

from pistonnes.cli import main

sys.exit(main())
