"""`python -m p3dx_web`: the same as the `p3dx-web` command."""

import sys

from p3dx_web.cli import main

sys.exit(main())
