"""Work spread over Ray: a cluster connection, tasks with retries and progress, result tables.

Ray is imported only inside the functions that need it, so importing this package (and so
`crash_analysis`) never imports Ray; the `batch` extra installs it.
"""
