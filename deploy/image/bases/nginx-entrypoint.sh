#!/bin/bash
# Render the templates with only the variables the environment defines, then run nginx.
set -euo pipefail
defined=$(compgen -e | sed 's/.*/${&}/' | tr '\n' ' ')
for template in /etc/nginx/templates/*.template; do
  [[ -e $template ]] || continue
  name=$(basename "$template" .template)
  envsubst "$defined" <"$template" >"/etc/nginx/conf.d/$name"
done
exec "$@"
