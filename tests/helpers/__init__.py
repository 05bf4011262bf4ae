"""Code shared by the tests (not tests themselves): import it as ``tests.helpers.<module>``."""
