# Redocly's recommended rules, with one exception: the project declares no license yet, and
# the document must not invent one (info-license asks for it).
extends:
  - recommended
rules:
  info-license: off
