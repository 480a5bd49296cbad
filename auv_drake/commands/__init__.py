"""Pieces of the ``auv-drake`` command (``auv_drake.cli`` holds the parser and ``main``): the
typed, bounded option values and output checks every sub-command shares (``options``) and the
``observer-design`` sub-command (``observer_design``)."""
