/* Deliberately empty. Material's offline plugin would load its iframe-worker shim from unpkg.com
   (search from file:// runs in a Web Worker that browsers block there); this site loads nothing
   from the network, so the shim's place is taken by this file. Navigation, equations and the
   pages work from file://; search needs the site served: python -m http.server -d site */
