"""paintfarm service: the product's entry points (the HTTP API, the CLI), one package per concern.

    service/cli.py      the `paintfarm` command (imports each concern lazily, per subcommand)
    service/api/        the FastAPI app, routes, schemas, pages            -> course, auth, jobs
    service/course/     batches, submissions, grading, reports              -> jobs
    service/auth/       tokens, quotas, rate limits                          -> jobs
    service/jobs/       the job state machine, records, store, convergence   -> workers -> tracer
    service/config.py   every setting and constant; service/errors.py: the error shape (any may use them)

Imports run one way along the arrows (tests/test_layers.py checks it).
"""
