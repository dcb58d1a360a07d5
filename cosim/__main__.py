import sys

from cosim.shared.signals import Interrupted, install_process_handlers, pause_point, stop_raising

install_process_handlers()   # first: SIGINT and SIGTERM are handled alike from here on (README, Reliability)
try:
    pause_point("imports")
    from cosim.cli import main
    sys.exit(main())
except Interrupted as exc:   # during the imports, or between the command and the exit: nothing was being written
    print(f"interrupted by {exc.name} outside a run: no results were being written", file=sys.stderr)
    sys.exit(exc.exit_code)
finally:
    stop_raising()           # a signal during the exit itself has nothing left to stop
