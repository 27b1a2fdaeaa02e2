import sys

from quadlink.cli import main

sys.exit(main())
