import os
import sys

from .cli import main

code = main()
sys.stdout.flush()
sys.stderr.flush()
# Everything is finished and closed by now (log file, FMU instances). Skip the interpreter's
# teardown: with pythonfmu's FMUs loaded it aborts now and then ("corrupted double-linked list",
# about 1 run in 100 here), which would turn a finished run into exit code 134.
os._exit(code)
