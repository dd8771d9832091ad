import jax

# float64 for accuracy: enabled here, at the application edge, never inside the library.
jax.config.update("jax_enable_x64", True)
# as diffrax's tests do: an implicit broadcast between arrays of different ranks is a bug
jax.config.update("jax_numpy_rank_promotion", "raise")
