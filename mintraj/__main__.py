import sys

from mintraj.cli import main

sys.exit(main())
