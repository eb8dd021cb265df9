"""`python -m emulator`: the same as the `p3dx-emulator` command."""

import sys

from .cli import main

sys.exit(main())
