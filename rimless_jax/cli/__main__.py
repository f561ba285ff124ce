"""``python -m rimless_jax.cli``: the same as the ``rimless-jax`` console script."""

import sys

from rimless_jax.cli import main

sys.exit(main())
