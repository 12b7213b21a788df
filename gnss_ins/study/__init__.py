"""Research studies: outage, Monte-Carlo and sweep runs, on a local pool or Dask."""
