"""``twinrig report``: the thesis's figures of a plan or a run as PNGs, and one
self-contained HTML page with them, the metrics (with units) and the provenance.

- :mod:`twinrig.figures.source`: which folder is what (plan, run, scenario) and the plan of a run;
- :mod:`twinrig.figures.common`: the figure record and the drawing helpers;
- :mod:`twinrig.figures.belt`, :mod:`~twinrig.figures.arms`, :mod:`~twinrig.figures.gantry`
  (with :mod:`~twinrig.figures.coop`): each rig's figures, in the manner of ch. 2, 3 and 4;
- :mod:`twinrig.figures.units`: a metric's unit; :mod:`twinrig.figures.html`: the pages;
- :mod:`twinrig.figures.build`: :func:`write_report`;
  :mod:`twinrig.figures.regress_reports`: the reports of ``twinrig regress --report``.

matplotlib is imported only here (never by ``twinrig regress`` without ``--report``), and
renders without a display (figures are made without ``pyplot``; saving uses Agg).
"""
