"""Jobs: typed records, their SQL (``repository``), their rules (``transitions``), the API
process's job service (``service``), the one way in (``admission``), the hand-over to a
queue backend (``dispatch``), and the kinds of job (``kinds``).

Kept free of imports so that a worker process importing :mod:`service.jobs.kinds` pulls
in neither the web framework nor the database layer.
"""
