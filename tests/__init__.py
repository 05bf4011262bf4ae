"""The test suite, laid out like ``langnav/`` (one folder per architecture part, one per task).

Every folder is a package, so pytest imports each test module by its full dotted name
(``tests.tasks.r2r.test_r2r_v2``) with the repository root on ``sys.path``, and tests import
shared code the same way: ``tests.helpers.*`` (tiny configs, the REPL recorder, hand-made worlds,
the repository root) and ``tests.plugins.*`` (task modules registered from outside ``langnav/``).
"""
