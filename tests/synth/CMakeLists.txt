# Synthetic campus generator: owned by tests/synth.
