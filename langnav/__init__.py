"""langnav: language-conditioned navigation learning on navigation graphs, CPU-first.

Importing the package registers its Gymnasium environments (``langnav/GraphNav-v0``, ``langnav/ObjectNav-v0``).
"""

__version__ = "0.1.0"

from langnav.registration import register_envs

register_envs()
