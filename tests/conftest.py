import os

import jax

# the command line's compilation cache stays out of the tests (its own test sets it)
os.environ.setdefault("JAXROD_CACHE_DIR", "off")

# float64 for accuracy: enabled here, at the application edge, never inside the library.
jax.config.update("jax_enable_x64", True)
# as diffrax's tests do: an implicit broadcast between arrays of different ranks is a bug
jax.config.update("jax_numpy_rank_promotion", "raise")
