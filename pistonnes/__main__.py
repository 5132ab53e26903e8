import sys

from pistonnes.cli.main import main

sys.exit(main())
