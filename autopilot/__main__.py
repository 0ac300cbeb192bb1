import sys

from autopilot.app import main

sys.exit(main())
