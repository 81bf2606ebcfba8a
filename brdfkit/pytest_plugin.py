"""brdfkit's pytest plugin (the ``pytest11`` entry point ``brdfkit``, enabled by
installing brdfkit, as pytest-mpl's is): the contract suite of :mod:`brdfkit.contract`
for users' own BSDF plugins, with one line in a test file::

    from brdfkit.contract import suite
    TestMyBSDF = suite({"type": "my_bsdf"}, plugin="my_bsdf.py")

The plugin adds

* the marker ``bsdf_contract`` (every contract test carries it: ``-m bsdf_contract``
  runs them alone, ``-m "not bsdf_contract"`` leaves them out);
* the option ``--bsdf-variants=V1,V2`` (ini ``bsdf_variants``): the variants every
  suite tries, in place of each suite's own list;
* a report header line: brdfkit's, Mitsuba's and Dr.Jit's versions.

It imports Mitsuba only when a contract test runs, so that installing brdfkit costs
other test suites nothing.
"""


def pytest_addoption(parser):
    group = parser.getgroup("brdfkit", "brdfkit's BSDF contract suite")
    group.addoption("--bsdf-variants", default=None, metavar="V1,V2",
                    help="Mitsuba variants the contract suites try (default: each "
                         "suite's own; those that cannot run here are skipped)")
    parser.addini("bsdf_variants", "Mitsuba variants the contract suites try", default="")


def pytest_configure(config):
    config.addinivalue_line("markers", "bsdf_contract: a test of brdfkit's BSDF contract "
                                       "suite (brdfkit.contract)")


def variants_option(config):
    """The variants given by ``--bsdf-variants`` or the ini key, or None."""
    text = config.getoption("--bsdf-variants") or config.getini("bsdf_variants")
    names = tuple(v.strip() for v in str(text or "").split(",") if v.strip())
    return names or None


def pytest_collection_modifyitems(config, items):
    """With ``--bsdf-variants``, every contract suite's variants test runs those."""
    wanted = variants_option(config)
    if not wanted:
        return
    for item in list(items):
        callspec = getattr(item, "callspec", None)
        if (item.get_closest_marker("bsdf_contract") and callspec is not None and
                "variant" in callspec.params and callspec.params["variant"] not in wanted):
            items.remove(item)
            config.hook.pytest_deselected(items=[item])


def pytest_report_header(config):
    from importlib import metadata
    out = []
    for dist in ("brdfkit", "mitsuba", "drjit"):
        try:
            out.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            out.append(f"{dist} (not installed)")
    return "brdfkit contract suite: " + ", ".join(out)
