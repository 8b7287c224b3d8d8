"""Code shared by the tests and the helper processes they start."""
