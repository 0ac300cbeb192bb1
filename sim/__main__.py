import signal
import sys

# Until the process loop's StopSignal takes SIGINT over: a Ctrl-C during the imports (a second or
# two of numba and numpy) would print a traceback. The launcher stops us with SIGTERM anyway.
signal.signal(signal.SIGINT, signal.SIG_IGN)

from sim.process import main  # noqa: E402 - after the signal disposition, on purpose

sys.exit(main())
