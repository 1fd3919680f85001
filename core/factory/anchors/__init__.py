"""Anchor poses: the poses rollouts grow backwards from (the settled sitting pose, the
first contact before a lift), found in the CMU clips (``detect``), listed for review in
``anchors.csv``, each with an object fitted under it (``fit``), and a file format users
can write (``anchor``)."""
