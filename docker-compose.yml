# The deployment (Postgres, Redis, the API and N workers) arrives with the service (issue 4).
# Until then gaitplan is the solver library and its command line; see README.md.
services: {}
