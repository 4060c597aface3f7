"""gridplan's HTTP service: POST /plan on a durable job queue over a local process pool.

Where a request becomes a job, a job a planner call, and a path a database row:

* ``routes/plan.py`` validates the request (``planning.py``) and accepts it
  (``jobs.py``: one transaction writes the ``queued`` row),
* ``queue/`` hands the job to a backend (``local``: a pool of worker processes),
* ``worker.py`` runs ``planners.plan`` inside a worker process,
* ``store.py`` writes the outcome back (one transaction), and the route answers.

Worker processes import ``service.worker`` alone, so this package imports nothing on
its own: the web stack stays out of the pool. Entry points: ``service.app.create_app``
and ``service.cli.main``.
"""
