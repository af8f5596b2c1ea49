"""RideSafe Celery worker: the app, thin tasks, and the request schemas.

Only :mod:`worker.tasks` imports the solver; :mod:`worker.celery_app` and
:mod:`worker.schemas` do not, so the API can import them.
"""
