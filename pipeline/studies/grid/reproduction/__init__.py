"""The reproduction of the paper's two grid studies, one cause at a time, as a study of its
own (``sweep=reproduction``): its configuration (``conf``), the variants and the paper's
method (``variants``), its job (``study``: each study run as it would run alone, then
measured), every published number and claim measured on the finished cubes as typed
records (``measures``: ``Reproduction``, written as ``reproduction.json`` beside the
stores, where the grid report finds it), the document with the sentences that explain each
difference (``report``) and its figures (``figures``).  It decides no value of a cube: each
study's own code does.
"""
