# Cross-module and database tests, and the synthetic scene generator (synth/).
add_subdirectory(synth)
