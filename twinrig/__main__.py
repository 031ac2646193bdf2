import sys

from twinrig.cli import main

sys.exit(main())
