# Cross-module and database tests.
