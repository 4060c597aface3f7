"""Machinery with no planning in it: the open list every search uses, the LRU every cache
uses, and where numba keeps the compiled kernels.

Imports nothing itself: :mod:`.jitcache` must run before numba is configured.
"""
