"""``medusa-monitor web``: the ground station as a page served on loopback by default.

:mod:`.tracks` (thinned, bounded tracks), :mod:`.state` (the fleet as JSON), :mod:`.replay`
(a .tlog with a time slider), :mod:`.station` (the state and a page's asks), :mod:`.server`
(aiohttp: HTTP and the WebSocket), :mod:`.run` (the command line's part); ``static/``: the
page and the vendored libraries (``static/vendor/MANIFEST.md``). See docs/web-monitor.md.
"""
