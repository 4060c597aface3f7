"""HTTP-level tests of the gridplan service (each against a real server subprocess)."""
