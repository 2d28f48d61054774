"""Running many jobs: the local pool and Dask, yade-batch tables, the cost model, convergence
reruns, reproduction and record integrity, aggregation.
"""
