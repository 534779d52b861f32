"""``tpil reproduce``: the paper's tables, and the tables beyond it, row by row and resumable.

- :mod:`~tpil.reproduce.rows`: the paper's numbers and every table's rows;
- :mod:`~tpil.reproduce.command`: the command's one config, :class:`~tpil.reproduce.command.ReproduceConfig`,
  which every table module takes;
- :mod:`~tpil.reproduce.representation`: Tables I and II;
- :mod:`~tpil.reproduce.imitation`: Table III, the learnability ladder and Fig. 5;
- :mod:`~tpil.reproduce.demos`: imitation from many demonstrations;
- :mod:`~tpil.reproduce.plan`: ``--all``'s stages, ``--plan`` and the progress line;
- :mod:`~tpil.reproduce.markdown`: the tables as markdown;
- :mod:`~tpil.reproduce.run`: the command, one table or all.
"""
