import jax

# float64 for accuracy: enabled here, at the application edge, never inside the library.
jax.config.update("jax_enable_x64", True)
