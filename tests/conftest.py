"""Makes the helpers in this folder (``scan_fakes``) importable from every test folder."""
