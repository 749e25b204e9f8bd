"""ManiSkill3 through a host-callback bridge (SPEC section 6, docs/maniskill.md).

``tasks.py``: the four tasks and their reward terms; ``bridge.py``: the worker
pool and the batched, ordered ``io_callback``; ``worker.py``: one ManiSkill env
per worker process.
"""
