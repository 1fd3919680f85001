"""``python -m core``: the command line.

A command that loaded torch ends with ``os._exit`` once its output is flushed: the
interpreter's own teardown of torch takes 0.4-0.5 s on this 2-core machine (``python -c
"import torch"`` 1.82 s, 1.37 s ending so), a sixth of ``python -m core sample``. Every
command has closed its files by the time it returns (no command starts threads or
processes of its own), so nothing is lost; errors and ``--help`` leave as before."""

import os
import sys

from core.cli import main

code = main()
if "torch" in sys.modules:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
sys.exit(code)
