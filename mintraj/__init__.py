"""The `mintraj` command line and the end-to-end flight test that ties the packages together."""
