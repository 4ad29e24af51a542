"""Tools that orchestrate the domain packages: rfpt-run, rfpt-sweep, rfpt-bench, rfpt-param."""
