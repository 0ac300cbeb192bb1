import sys

from sim.app import main

sys.exit(main())
