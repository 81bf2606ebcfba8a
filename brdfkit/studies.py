"""Studies (speed against accuracy, stability, fitting, model selection).

Registry of study functions by name, dispatched by ``brdfkit study NAME`` and by
report specs.  Empty until the studies land.
"""

STUDIES = {}

#: ``{study name: function(data, out) -> HTML section}`` for the report.
STUDY_HTML = {}
