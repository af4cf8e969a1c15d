"""The PyBullet backend: a KUKA iiwa leg kicking a ball into a goal.

``PyBulletBackend(task, **options)``; see :mod:`kickctl.backends.pybullet.backend`
and ``docs/scene.md``.
"""

from kickctl.backends.pybullet.backend import PyBulletBackend

__all__ = ["PyBulletBackend"]
