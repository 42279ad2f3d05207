"""The ``ta40`` commands and the pytest plugin: the top layer, which nothing else imports."""
