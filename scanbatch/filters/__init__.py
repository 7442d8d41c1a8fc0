"""The laser_filters filters: one module each, over the framework beside them (base: ScanFilter and
FilterContext; params: declaring and checking parameters; spec: FilterSpec and the entries of a filter
list; registry: type names -> classes, building configured filters; notes: chain warnings; catalog: the
filters' documentation) and the helpers they share in ``kernels``. Nothing here imports scanbatch.chain.
"""
