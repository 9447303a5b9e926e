# Debian's nginx started the way nginx:1.27-bookworm starts: each /etc/nginx/templates/*.template becomes
# /etc/nginx/conf.d/*.conf with the environment's ${VARIABLES} filled in (nginx's own $variables kept).
FROM interject-local/debian:bookworm
RUN apt-get update && apt-get install -y --no-install-recommends nginx gettext-base \
    && apt-get clean && rm -rf /var/lib/apt/lists/* /etc/nginx/sites-enabled/default \
    && ln -sf /dev/stdout /var/log/nginx/access.log && ln -sf /dev/stderr /var/log/nginx/error.log
COPY nginx-entrypoint.sh /usr/local/bin/docker-entrypoint.sh
EXPOSE 80
STOPSIGNAL SIGQUIT
ENTRYPOINT ["docker-entrypoint.sh"]
CMD ["nginx", "-g", "daemon off;"]
