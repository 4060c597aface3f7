"""Thin routers, one per domain; the work happens in intake, store and queue."""
